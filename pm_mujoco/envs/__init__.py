"""Environments: the dm_control suite tasks, the Gymnasium ids and the controller-as-policy adapter."""
