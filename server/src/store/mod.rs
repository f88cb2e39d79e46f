//! SQLite persistence with versioned migrations.
