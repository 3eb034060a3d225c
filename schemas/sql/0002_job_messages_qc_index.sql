-- Schema version 2: jobs record why they failed, and the QC report's
-- "flagged frames" query gets an index (it scanned qc_results in version 1).
ALTER TABLE jobs ADD COLUMN message TEXT NOT NULL DEFAULT '';
CREATE INDEX qc_results_flagged ON qc_results(check_name, frame_id) WHERE flagged = 1;
