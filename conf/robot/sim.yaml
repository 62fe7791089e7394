# The MuJoCo twin (default). The twin's own settings live in conf/world/; this group only
# says which backend the evaluate stage drives. `robot=hardware` selects the real arm.
backend: sim            # sim | hardware
period_s: 0.1           # control period in s (10 Hz, paper)
dry_run: false          # unused by the twin; kept so both backends have the same keys
