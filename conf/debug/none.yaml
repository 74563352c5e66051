# @package _global_
# No debug profile (the default). debug=tiny shrinks a run to seconds.
