# @package _global_
# debug=tiny shrinks any command to a run of seconds. Tests and CI use it. It names the run;
# each command's own keys are in conf/debug/<command's config>/tiny.yaml, which that command's
# defaults list picks with `optional debug/<config>@_global_: ${debug}`, so that no command's
# run config records another command's keys.
name: tiny
