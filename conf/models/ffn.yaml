# The paper's non-recurrent baseline (Fig. 7a): CNN + MLP from (i_t, a_t) only.
kind: ffn
encoder:
  kind: keypoint      # keypoint (spatial softmax, EIPL SARNN) | cnn (plain CNN, EIPL CNNRNN) | centroid (red pixels, no weights: a diagnostic)
  channels: [8, 16, 16]   # output channels per convolution (EIPL SARNN: 16, 32 at full resolution; fewer here for CPU speed)
  strides: [2, 2, 1]      # one stride per convolution
  kernel_size: 3
  negative_slope: 0.01    # LeakyReLU slope
  num_keypoints: 8        # keypoint: attention maps; f_t has 2 x num_keypoints coordinates
  temperature: 0.0001     # keypoint: spatial-softmax temperature (EIPL SARNN default)
  feature_dim: 10         # cnn: size of f_t (EIPL CNNRNN)
  colour: rgb             # rgb | opponent (each pixel minus its channel mean: colour without brightness)
hidden_dim: 50          # size of the pre_output layer the PCA reads (Fig. 7a red box)
mlp_dims: [100]         # ffn/tdnn: hidden layers before pre_output (unused by lstm/gru)
negative_slope: 0.01    # LeakyReLU slope of the ffn/tdnn layers
joint_dim: 5            # j1..j4 + gripper
image_height: 64        # must match the dataset's frames
image_width: 128
image_channels: 3
predict_image: false    # also predict the next frame (EIPL-style image loss); off in the paper
image_scale: 4          # the predicted next frame is average-pooled by this factor
gripper:                # how the run-time policy sends the predicted gripper command
  mode: continuous      # continuous (as predicted: the paper) | hysteresis (switched open/closed)
  close_above: 0.7      # hysteresis: close past this fraction of the open -> closed range (EIPL robosuite)
  open_below: 0.3       # hysteresis: open again below this fraction
feature_velocity: 0.0   # lstm/gru: also feed g * (f_t - f_{t-1}), the image velocity (0 = off: the paper)
action_space: joint     # joint (the paper: j1..j4 in rad) | tool: the tool point (x, y, z, pitch) in and out, joints by inverse kinematics
memory_steps: 0         # lstm/gru: the recurrent state starts afresh every this many steps, in training and at run time (robomimic's RNN horizon); 0 = never (the paper)
frames: 2               # tdnn: the frames it reads, f_{t-frames+1} ... f_t (the paper: 2, frames t-1 and t); 2 for the others
chunk: 1                # action chunks (ACT): also predict the commands up to t+chunk; run time sends the mean of every prediction for a step (1 = the paper)
chunk_decay: 0.0        # chunk > 1: ensemble weights exp(-chunk_decay * i), i = 0 the oldest prediction (ACT's m; > 0 smoother, < 0 quicker; 0 = a plain mean)
