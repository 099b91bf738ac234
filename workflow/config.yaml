# osteomap cohort workflow (workflow/Snakefile); every key can be set with --config key=value.
# Spine cases: one of
verse: ""              # a VerSe layout: rawdata/sub-*/<prefix>_ct.nii.gz with derivatives/sub-*/…
manifest: ""           # a CSV manifest: subject,image,labels[,centroids] (paths relative to it)
# Follow-up pairs (optional): subject,baseline_image,baseline_labels,followup_image,followup_labels
followup_manifest: ""
out: "results"         # output folder: OUT/<subject>/ per case, the data-set files in OUT/
osteomap: "osteomap"   # the program (on PATH by default)
spine_args: ""         # more options of `osteomap spine`, e.g. "--regions paper --no-stability"
followup_args: ""      # more options of `osteomap followup`, e.g. "--convention wrist"
report: false          # true: also OUT/report.html, the cohort page (osteomap report OUT)
report_args: ""        # more options of `osteomap report`, e.g. "--max-subjects 100"
# Memory per job (mem_mb = base + per_mvoxel × million voxels of the image; × attempt on a retry):
# bench/README.md "Cohorts" has the measurements these come from.
memory:
  spine_base_mb: 300
  spine_mb_per_mvoxel: 40
  followup_base_mb: 300
  followup_mb_per_mvoxel: 60
