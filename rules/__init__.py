"""The built-in traffic rules (`*.stl`), shipped with stlkit as package data."""
