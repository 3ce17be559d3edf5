"""The application layer between the web and CLI front ends and the core and storage: each
module owns the transactions of its use cases (accounts so far)."""
