"""Data files in and out: tables, EMG, C3D, results, atomic writes."""
