//! Driver conformance kit (filled in by the HAL work).
