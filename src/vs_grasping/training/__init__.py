"""Detector training (not run on the robot): simulator-rendered data sets, the PyTorch model, the
training and ONNX export (`rosrun vs_grasping train_detector`; needs requirements-train.txt)."""
