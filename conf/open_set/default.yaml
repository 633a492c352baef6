# @package experiment.open_set
# The "not in the database" decision (issue 25; tactile_jax.OpenSetConfig). Every summary reports
# the rate of answers whose fit (how far the contacts lie from the answer's surface) exceeds
# threshold_mm (null: the sensor profile's calibrated value, experiments/results/open_set.md). The protocol's switches:
#   unknown: [names]      database objects no run may answer (objects "never scanned")
#   unknown_folder: true  so are all objects of db.folder (beside a catalog subset)
#   leave_one_out: true   every variant also runs with the true object left out of the database
# An experiment file sets these under experiment.open_set (conf/experiment/open_set.yaml).
threshold_mm: null
statistic: rms         # of the answer's contact distances: rms, p90, max, or rms_wrist (each
                       # grasp's patch moved by its MAP wrist offset first; needs +fusion.grasp_ids=true)
unknown: []
unknown_folder: false
leave_one_out: false
