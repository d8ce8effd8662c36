"""Test helpers (not tests): shared by several test modules."""
