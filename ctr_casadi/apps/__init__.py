"""What users build on the models: following actuator paths, batches of solves, Rerun recordings
and matplotlib figures."""
