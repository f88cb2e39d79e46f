//! Tasks: delivery (and return) jobs for formations, their states and the queue policy.
