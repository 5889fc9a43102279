"""Communication between the leader and the agents: channels, messages and traffic
(:mod:`armsync.communication.log`), what a receiver predicts between messages
(:mod:`armsync.communication.predictors`) and the links' rules, delays and losses
(:mod:`armsync.communication.links`)."""
