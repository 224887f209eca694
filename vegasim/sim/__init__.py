"""Nonlinear simulation: the compiled flight kernel, one flight, batches and campaigns (records,
``runs.parquet``), nominal flights under the design profiles and the content digests of a run's
inputs, and the paper's nonlinear validation (controllers over the same campaigns, Fig. 19-20).
"""
from ._batch import run_batch, CaseStream, CASE_KEYS
from ._records import (load_runs, CaseRecord, read_records, scan_records, records_frame, RecordsError, RecordScan,
                       DONE_STATUSES, STATUSES, METRIC_COLUMNS)
from ._campaign import (dispersed_cases, iter_dispersed_cases, run_campaign, summarise, compare, INDICATORS,
                        DISTRIBUTIONS, load_meta, campaign_differences, CAMPAIGN_FORMAT, Campaign)
from ._flight import DIVERGENCE_LIMITS, FlightResult, integration_check, portable_wind, simulate, simulate_many
from ._setup import NOISE_STD
from ._flights import FlightSet, nominal_flights, gust_wavelength_sweep
from ._kernel import CHUNK, N_BUFFER, N_SUB, controller_coefficients, flight_kernel
from ._lanes import lane_kernel, vector_isa
from ._validation import (flight_set_objective, PAPER_FIG20, COMPLIANCE, CampaignHistories, campaign_histories, compliance_table, fig20_table,
                          load_validation, paper_comparison, run_validation, validation_profiles, worst_case_flights)
from ._provenance import (mission_digest, mission_files, schedule_digest, wind_digest, code_digest, portable_path, file_digest,
                          SHORT)

__all__ = ["load_runs", "run_batch", "CaseStream", "CaseRecord", "read_records", "scan_records", "records_frame",
           "RecordsError", "RecordScan", "CASE_KEYS", "DONE_STATUSES", "STATUSES", "METRIC_COLUMNS",
           "dispersed_cases", "iter_dispersed_cases", "run_campaign", "summarise", "compare", "INDICATORS",
           "DISTRIBUTIONS", "load_meta", "campaign_differences", "CAMPAIGN_FORMAT", "Campaign", "DIVERGENCE_LIMITS",
           "FlightResult",
           "NOISE_STD", "integration_check", "portable_wind", "simulate", "simulate_many", "FlightSet", "nominal_flights",
           "gust_wavelength_sweep",
           "CHUNK", "N_BUFFER", "N_SUB", "controller_coefficients", "flight_kernel", "lane_kernel", "vector_isa",
           "mission_digest",
           "mission_files", "schedule_digest", "wind_digest", "code_digest", "portable_path", "file_digest",
           "SHORT", "PAPER_FIG20", "COMPLIANCE", "CampaignHistories", "campaign_histories", "compliance_table",
           "fig20_table", "load_validation", "paper_comparison", "run_validation", "validation_profiles",
           "worst_case_flights", "flight_set_objective"]
