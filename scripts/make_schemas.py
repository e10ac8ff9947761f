"""Write the file formats' JSON Schemas to schemas/ (rerun after changing the models)."""

import json
from pathlib import Path

from designer._schemas import json_schemas

if __name__ == "__main__":
    folder = Path(__file__).resolve().parent.parent / "schemas"
    folder.mkdir(exist_ok=True)
    for name, schema in json_schemas().items():
        (folder / name).write_text(json.dumps(schema, indent=2) + "\n")
        print(folder / name)
