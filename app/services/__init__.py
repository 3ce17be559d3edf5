"""The application layer between the web and CLI front ends and the core and storage: each
module owns the transactions of its use cases (accounts, notes) or reads stored records for
every front end alike (summaries: the condition table, campaign verdict and allowable drift
that the pages, the REST API and the PDF report all show)."""
