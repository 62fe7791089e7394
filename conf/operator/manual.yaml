# The operator teaching at belt speed (movgrasp.teleop.operator.OperatorConfig):
# the conventional method's 27 manual demonstrations.
name: manual
reaction_delay_s: 0.25        # reaction time while keeping up with a fast belt
reaction_jitter_s: 0.05       # larger spread: teaching at speed is hurried
perception_noise_m: 0.0015    # a moving object is judged less precisely
velocity_window_s: 0.5        # a person judges speed from the last ~0.5 s of motion (line fit)
prediction_gain: 0.85          # under-anticipates motion: trails the object more at higher speed
reach_lead_s: 2.0             # at speed the teacher gets ready early: reaches ~2 s before the meeting point
reach_time_s: 0.9             # duration of the reach from the initial posture
speed_cv: 0.15                # hurried reaches vary more between trials
hover_height_m: 0.05          # waits above the lane this far over the grasp point
meet_x_m: -0.03               # where along the belt the hand waits (just upstream of the robot)
blend_distance_m: 0.06        # merges onto the object over its last 6 cm of approach
hand_time_constant_s: 0.08    # the hand on the leader arm follows intent with this lag
descend_tol_m: 0.012          # descends once the gripper looks within 12 mm of the object
descend_step_m: 0.025         # descends at most 25 mm per 0.1 s
close_tol_m: 0.012           # closes on a rougher "looks centred"
close_tol_z_m: 0.015          # ... and its height within this (pads are 28 mm tall)
descend_blend: 0.6            # starts descending once 60 % merged onto the object
grasp_timing_sd_s: 0.03      # grasp-timing error (closing early/late), s
posture_noise_m: 0.003       # hand-placement error per axis
home_noise_rad: 0.02          # returns less exactly to the initial posture
close_steps: 4                # keeps following for 0.4 s while the fingers close
lift_height_m: 0.08           # lifts 8 cm ...
lift_inward_m: 0.05           # ... and draws the arm 5 cm in (straight up is out of reach at lane E)
lift_steps: 6                 # lift duration in steps
return_time_s: 1.6            # duration of the return to the initial posture
give_up_x_m: 0.14             # object past the robot: return without it
speed_error_gain: 1.0         # errors scale by 1 + gain*(v/v50 - 1): doubled at 100 rpm
reference_rpm: 50.0           # belt speed at which the error scales are as given
gripper_open: 0.017           # finger travel open: 74 mm pad gap (real stroke 20-75 mm)
gripper_close: -0.010         # closed target past contact, for grip force
min_grasp_z_m: 0.017          # keeps the pad bottoms off the belt
control_dt_s: 0.1             # the leader arm is sampled at 10 Hz
