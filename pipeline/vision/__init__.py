"""Vision: the regular and channel-separated convolutional autoencoders and their features."""
