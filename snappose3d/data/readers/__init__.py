"""Dataset readers: each official or common file layout into :class:`~snappose3d.data.rows.Rows` or motion arrays."""
