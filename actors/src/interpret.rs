//! The interpret actor: runs the neural network over the local grid while modelling an obstacle (paper §III-A) and publishes the integrated grid.
