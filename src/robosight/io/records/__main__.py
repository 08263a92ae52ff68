"""``python -m robosight.io.records``: regenerate the shipped JSON Schema files from the models."""

from robosight.io.records.schema import write_schemas

for path in write_schemas():
    print(f"wrote {path}")
