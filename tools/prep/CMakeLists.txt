# metawall-prep
