"""C sources of the paper's plants and of the shared FMI framework (built by fmi_pd.build)."""
