# @package _global_
# The paper's numbers of runs and steps, as each experiment file sets them.
