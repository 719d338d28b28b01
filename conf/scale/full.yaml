# @package _global_
# The sizes of the groups and the experiment, unchanged.
scale: full
