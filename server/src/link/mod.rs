//! The robot link: the serial wire protocol (pure) and its tokio-serial transport.
