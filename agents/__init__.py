"""Scripted and learned policies for the coopfdi envs."""
