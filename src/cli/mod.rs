//! The command line, a module per subcommand: each parses its flags, calls the libraries and prints.

pub mod config;
