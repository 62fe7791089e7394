# The careful operator of the 3 slow demonstrations (movgrasp.teleop.operator.OperatorConfig).
name: careful
reaction_delay_s: 0.2         # visual reaction time of an attentive person (~200 ms)
reaction_jitter_s: 0.03       # trial-to-trial spread of that reaction time
perception_noise_m: 0.001     # how precisely a person judges the object's position by eye (1 mm)
velocity_window_s: 0.5        # a person judges speed from the last ~0.5 s of motion (line fit)
prediction_gain: 1.0          # at 50 rpm a careful person fully anticipates the object's motion
reach_lead_s: 1.4             # starts reaching when the object is ~1.4 s from the meeting point
reach_time_s: 0.9             # duration of the reach from the initial posture
speed_cv: 0.08                # movement-speed variation between trials (coefficient of variation)
hover_height_m: 0.05          # waits above the lane this far over the grasp point
meet_x_m: -0.03               # where along the belt the hand waits (just upstream of the robot)
blend_distance_m: 0.06        # merges onto the object over its last 6 cm of approach
hand_time_constant_s: 0.08    # the hand on the leader arm follows intent with this lag
descend_tol_m: 0.012          # descends once the gripper looks within 12 mm of the object
descend_step_m: 0.025         # descends at most 25 mm per 0.1 s
close_tol_m: 0.010            # closes when the object looks centred within 10 mm
close_tol_z_m: 0.012          # ... and its height within this (pads are 28 mm tall)
descend_blend: 0.6            # starts descending once 60 % merged onto the object
grasp_timing_sd_s: 0.02       # grasp-timing error (closing early/late), s
posture_noise_m: 0.0015       # constant hand-placement error per axis
home_noise_rad: 0.01          # error in returning to the initial posture
close_steps: 4                # keeps following for 0.4 s while the fingers close
lift_height_m: 0.08           # lifts 8 cm ...
lift_inward_m: 0.05           # ... and draws the arm 5 cm in (straight up is out of reach at lane E)
lift_steps: 6                 # lift duration in steps
return_time_s: 1.6            # duration of the return to the initial posture
give_up_x_m: 0.14             # object past the robot: return without it
speed_error_gain: 0.0         # careful: errors do not grow with belt speed
reference_rpm: 50.0           # belt speed at which the error scales are as given
gripper_open: 0.017           # finger travel open: 74 mm pad gap (real stroke 20-75 mm)
gripper_close: -0.010         # closed target past contact, for grip force
min_grasp_z_m: 0.017          # keeps the pad bottoms off the belt
control_dt_s: 0.1             # the leader arm is sampled at 10 Hz
