"""Stereo data: pair type, dataset formats and readers, procedural generator (lazy: torch)."""

from .pair import StereoPair

__all__ = ['StereoPair']
