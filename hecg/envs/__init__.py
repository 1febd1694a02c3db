"""Environments: the protocol, VirtualHome, fault injection."""
