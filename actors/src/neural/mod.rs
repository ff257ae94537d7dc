//! Neural sensor interpretation: the network, its training, the local grid (paper §III-A).
