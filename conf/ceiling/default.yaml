# The `ceiling` stage (movgrasp.ceiling): the twin's ideal ground-truth controller (it reads the
# simulator's state, never the camera) over these tasks of `eval`, with eval's trial seeds,
# into <paths.results>/ceiling/: where the twin itself stops being graspable.
tasks: [generalisation]
