# Options every run of this workflow gets (Snakemake reads profiles/default/ by itself; pass
# `--workflow-profile none` to leave it out).
# A failed job prints its log: the log holds the error that names the file, line and key (without
# this the console said only which job failed and where its log is).
show-failed-logs: true
