"""Data folder shipped inside the baseplace package as app.sample_logs (see app/resources.py)."""
