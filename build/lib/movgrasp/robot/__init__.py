"""Robot backends behind one interface: the MuJoCo twin and Dynamixel hardware."""
