//! Generation of the neural network's training and test data from the simulator's sensor models.
