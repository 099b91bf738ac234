# Snakemake 7 profile: every job of workflow/Snakefile submitted to Slurm with sbatch, with the threads,
# memory and time its rule computes from the input's size.
#   snakemake -s workflow/Snakefile --profile workflow/profiles/slurm --config manifest=cases.csv out=results
# Set the partition (and an account, if your site needs one) with --default-resources slurm_partition=… or
# edit the lines below. Logs: logs/slurm/<rule>-<jobid>-<slurm job id>.log under the working directory.
cluster: >-
  mkdir -p logs/slurm &&
  sbatch
  --parsable
  --job-name=osteomap-{rule}-{jobid}
  --cpus-per-task={threads}
  --mem={resources.mem_mb}
  --time={resources.runtime}
  --partition={resources.slurm_partition}
  --output=logs/slurm/{rule}-{jobid}-%j.log
cluster-cancel: scancel
default-resources:
  - mem_mb=1000
  - runtime=30
  - slurm_partition=main
jobs: 100                 # jobs queued or running at once
max-jobs-per-second: 10   # be kind to the scheduler
latency-wait: 60          # shared file systems show outputs late
keep-going: true          # a crashed subject does not stop the others (a refused one is recorded anyway)
rerun-incomplete: true
restart-times: 1          # one retry, with more memory (mem_mb × attempt)
printshellcmds: true
scheduler: greedy         # the ILP scheduler's solver costs seconds per step; every job here is alike
local-cores: 1
