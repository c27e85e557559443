"""Batch reconstruction over many recordings: what to run (items, manifests), when an item is done (content
hashes and markers), the batch report, and merging per-item results into one dataset. No ROS and no Ray here: the
runner that schedules items on Ray lives in reisom_nodes.batch."""

from reisom_core.batch.fingerprint import content_digest, item_key
from reisom_core.batch.items import BatchItem, default_item_id, find_gt, load_items, read_manifest
from reisom_core.batch.ledger import ITEM_MARKER, ItemOutcome, done_key, mark_done
from reisom_core.batch.report import BATCH_FILE, BatchReport, format_table

__all__ = ["BATCH_FILE", "BatchItem", "BatchReport", "ITEM_MARKER", "ItemOutcome", "content_digest",
           "default_item_id", "done_key", "find_gt", "format_table", "item_key", "load_items", "mark_done",
           "read_manifest"]
