"""Vision: the regular and channel-separated convolutional autoencoders, their training, features and object probe."""
