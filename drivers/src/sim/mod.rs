//! The simulator: world, ray casting, sensor models, drive kinematics with
//! slip and drift, encoder odometry beside the true pose.
