//! Shared support for servolab's workspace-level integration tests (in `tests/`).
#![deny(missing_docs)]
