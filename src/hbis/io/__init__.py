"""Record input/output: units, release-test records, device tests, ground motions, strict JSON."""
