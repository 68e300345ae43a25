"""A search's episodes as a Parquet dataset (falsify's and estimate's --out), a part file per
batch, each written whole: a search killed mid-batch leaves the parts before it readable."""

from __future__ import annotations

from pathlib import Path

from harness.files import make_directory


class PartFiles:
    """A search's episodes as a Parquet dataset, a part file per batch written whole."""

    def __init__(self, directory: Path, on_write=None):
        self.directory = make_directory(directory, label="--out", parents=True)
        self.on_write = on_write  # called with the dataset's directory after each part
        self.next = len(list(self.directory.glob("part-*.parquet")))
        self.schema = None

    def write(self, rows: list[dict]) -> None:
        import pyarrow as pa
        import pyarrow.parquet as pq

        from harness.files import atomic_path

        if not rows:
            return
        if self.schema is None:
            fields = [pa.field("point", pa.int64()), pa.field("failed", pa.bool_())]
            fields += [pa.field(k, pa.float64()) for k in rows[0]
                       if k not in ("point", "failed")]
            self.schema = pa.schema(fields)
        table = pa.Table.from_pylist(rows, schema=self.schema)
        with atomic_path(self.directory / f"part-{self.next:05d}.parquet") as tmp:
            pq.write_table(table, tmp)
        self.next += 1
        if self.on_write is not None:
            self.on_write(self.directory)
