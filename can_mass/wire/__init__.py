"""The wire format: DBC (ICD v1), E2E codec, frame checking, bus opening, logs."""
