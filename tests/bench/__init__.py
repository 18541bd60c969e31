"""Tests of raysensor.bench, a module each; a package, as its module names (test_effects) repeat those of tests/."""
