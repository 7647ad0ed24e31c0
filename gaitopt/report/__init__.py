"""Plots and reports: free functions of results. The solver core never imports matplotlib."""
