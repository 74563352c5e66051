# gazebench eval: the policy in checkpoint=<run> (its network, gaze source and env).
name: trained
