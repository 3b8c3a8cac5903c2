"""The run record: staging and publishing, the CSV codec, file names, the record and its readers."""
