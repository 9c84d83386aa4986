//! End-to-end tests live in `tests/tests/`; they run the workspace's
//! binaries (`coordinator`, `tfsi-solid`, `tfsi-fluid`) as a user would.
