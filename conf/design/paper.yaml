# @package _global_
# The paper's training as written: the defaults of conf/models/ and conf/train/ (end to
# end, RGB, spatial-softmax temperature 1e-4, the predicted gripper command sent as is).
