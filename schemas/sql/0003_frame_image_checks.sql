-- Schema version 3: what the first stage that decoded a frame image found, so
-- that every later stage honours it without decoding the file again
-- (Store::record_image_checks):
--   - an image that decodes keeps status 'ok' and gets its decoded size
--     (width_px, height_px; NULL = no stage has decoded it yet), which the COCO
--     export writes as the image's size;
--   - one that does not decode becomes 'unreadable' (a file that vanished:
--     'missing') and `message` says which stage found it and why.
-- Re-ingesting the session (after replacing the file) writes the row afresh.
ALTER TABLE frame_images ADD COLUMN width_px INTEGER CHECK (width_px IS NULL OR width_px > 0);
ALTER TABLE frame_images ADD COLUMN height_px INTEGER CHECK (height_px IS NULL OR height_px > 0);
ALTER TABLE frame_images ADD COLUMN message TEXT NOT NULL DEFAULT '';
