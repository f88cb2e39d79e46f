//! Server configuration (TOML) and its defaults: the embedded simulated warehouse.
